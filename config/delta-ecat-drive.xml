<?xml version="1.0" encoding="UTF-8"?>
<!-- Written by delta-ecat-esi from the emulator's object dictionary: do not edit. -->
<EtherCATInfo xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="EtherCATInfo.xsd" Version="1.6">
  <Vendor>
    <Id>#x00000DE1</Id>
    <Name>delta-rt</Name>
  </Vendor>
  <Descriptions>
    <Groups>
      <Group>
        <Type>DeltaRtDrives</Type>
        <Name LcId="1033">delta-rt CiA 402 drives</Name>
      </Group>
    </Groups>
    <Devices>
      <Device Physics="YY">
        <Type ProductCode="#x00000402" RevisionNo="#x00000001">DELTA-ECAT-DRIVE</Type>
        <Name LcId="1033">DELTA-ECAT-DRIVE (CiA 402 servo drive, cyclic synchronous torque)</Name>
        <GroupType>DeltaRtDrives</GroupType>
        <Profile>
          <ProfileNo>402</ProfileNo>
          <AddInfo>2</AddInfo>
          <Dictionary>
            <DataTypes>
              <DataType><Name>UDINT</Name><BitSize>32</BitSize></DataType>
              <DataType><Name>USINT</Name><BitSize>8</BitSize></DataType>
              <DataType><Name>STRING(16)</Name><BitSize>128</BitSize></DataType>
              <DataType><Name>UINT</Name><BitSize>16</BitSize></DataType>
              <DataType><Name>BOOL</Name><BitSize>1</BitSize></DataType>
              <DataType><Name>INT</Name><BitSize>16</BitSize></DataType>
              <DataType><Name>SINT</Name><BitSize>8</BitSize></DataType>
              <DataType><Name>DINT</Name><BitSize>32</BitSize></DataType>
              <DataType><Name>DT1018</Name><BitSize>144</BitSize>
                <SubItem><SubIdx>0</SubIdx><Name>Number of entries</Name><Type>USINT</Type><BitSize>8</BitSize><BitOffs>0</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>1</SubIdx><Name>Vendor ID</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>16</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>2</SubIdx><Name>Product code</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>48</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>3</SubIdx><Name>Revision</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>80</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>4</SubIdx><Name>Serial number</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>112</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
              </DataType>
              <DataType><Name>DT10F1</Name><BitSize>64</BitSize>
                <SubItem><SubIdx>0</SubIdx><Name>Number of entries</Name><Type>USINT</Type><BitSize>8</BitSize><BitOffs>0</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>1</SubIdx><Name>Local error reaction</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>16</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>2</SubIdx><Name>Sync error counter limit</Name><Type>UINT</Type><BitSize>16</BitSize><BitOffs>48</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
              </DataType>
              <DataType><Name>DT1600</Name><BitSize>272</BitSize>
                <SubItem><SubIdx>0</SubIdx><Name>Number of entries</Name><Type>USINT</Type><BitSize>8</BitSize><BitOffs>0</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
                <SubItem><SubIdx>1</SubIdx><Name>Entry 1</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>16</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
                <SubItem><SubIdx>2</SubIdx><Name>Entry 2</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>48</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
                <SubItem><SubIdx>3</SubIdx><Name>Entry 3</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>80</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
                <SubItem><SubIdx>4</SubIdx><Name>Entry 4</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>112</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
                <SubItem><SubIdx>5</SubIdx><Name>Entry 5</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>144</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
                <SubItem><SubIdx>6</SubIdx><Name>Entry 6</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>176</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
                <SubItem><SubIdx>7</SubIdx><Name>Entry 7</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>208</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
                <SubItem><SubIdx>8</SubIdx><Name>Entry 8</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>240</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
              </DataType>
              <DataType><Name>DT1A00</Name><BitSize>272</BitSize>
                <SubItem><SubIdx>0</SubIdx><Name>Number of entries</Name><Type>USINT</Type><BitSize>8</BitSize><BitOffs>0</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
                <SubItem><SubIdx>1</SubIdx><Name>Entry 1</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>16</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
                <SubItem><SubIdx>2</SubIdx><Name>Entry 2</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>48</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
                <SubItem><SubIdx>3</SubIdx><Name>Entry 3</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>80</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
                <SubItem><SubIdx>4</SubIdx><Name>Entry 4</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>112</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
                <SubItem><SubIdx>5</SubIdx><Name>Entry 5</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>144</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
                <SubItem><SubIdx>6</SubIdx><Name>Entry 6</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>176</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
                <SubItem><SubIdx>7</SubIdx><Name>Entry 7</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>208</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
                <SubItem><SubIdx>8</SubIdx><Name>Entry 8</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>240</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
              </DataType>
              <DataType><Name>DT1C00</Name><BitSize>48</BitSize>
                <SubItem><SubIdx>0</SubIdx><Name>Number of sync managers</Name><Type>USINT</Type><BitSize>8</BitSize><BitOffs>0</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>1</SubIdx><Name>SM 0</Name><Type>USINT</Type><BitSize>8</BitSize><BitOffs>16</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>2</SubIdx><Name>SM 1</Name><Type>USINT</Type><BitSize>8</BitSize><BitOffs>24</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>3</SubIdx><Name>SM 2</Name><Type>USINT</Type><BitSize>8</BitSize><BitOffs>32</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>4</SubIdx><Name>SM 3</Name><Type>USINT</Type><BitSize>8</BitSize><BitOffs>40</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
              </DataType>
              <DataType><Name>DT1C12</Name><BitSize>32</BitSize>
                <SubItem><SubIdx>0</SubIdx><Name>Number of assigned PDOs</Name><Type>USINT</Type><BitSize>8</BitSize><BitOffs>0</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
                <SubItem><SubIdx>1</SubIdx><Name>PDO 1</Name><Type>UINT</Type><BitSize>16</BitSize><BitOffs>16</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
              </DataType>
              <DataType><Name>DT1C13</Name><BitSize>32</BitSize>
                <SubItem><SubIdx>0</SubIdx><Name>Number of assigned PDOs</Name><Type>USINT</Type><BitSize>8</BitSize><BitOffs>0</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
                <SubItem><SubIdx>1</SubIdx><Name>PDO 1</Name><Type>UINT</Type><BitSize>16</BitSize><BitOffs>16</BitOffs><Flags><Access WriteRestrictions="PreOp">rw</Access></Flags></SubItem>
              </DataType>
              <DataType><Name>DT1C32</Name><BitSize>241</BitSize>
                <SubItem><SubIdx>0</SubIdx><Name>Number of entries</Name><Type>USINT</Type><BitSize>8</BitSize><BitOffs>0</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>1</SubIdx><Name>Sync mode</Name><Type>UINT</Type><BitSize>16</BitSize><BitOffs>16</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>2</SubIdx><Name>Cycle time</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>32</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>3</SubIdx><Name>Shift time</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>64</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>4</SubIdx><Name>Sync modes supported</Name><Type>UINT</Type><BitSize>16</BitSize><BitOffs>96</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>5</SubIdx><Name>Minimum cycle time</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>112</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>6</SubIdx><Name>Calc and copy time</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>144</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>9</SubIdx><Name>Delay time</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>176</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>11</SubIdx><Name>SM event missed counter</Name><Type>UINT</Type><BitSize>16</BitSize><BitOffs>208</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>12</SubIdx><Name>Cycle time too small counter</Name><Type>UINT</Type><BitSize>16</BitSize><BitOffs>224</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>32</SubIdx><Name>Sync error</Name><Type>BOOL</Type><BitSize>1</BitSize><BitOffs>240</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
              </DataType>
              <DataType><Name>DT1C33</Name><BitSize>241</BitSize>
                <SubItem><SubIdx>0</SubIdx><Name>Number of entries</Name><Type>USINT</Type><BitSize>8</BitSize><BitOffs>0</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>1</SubIdx><Name>Sync mode</Name><Type>UINT</Type><BitSize>16</BitSize><BitOffs>16</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>2</SubIdx><Name>Cycle time</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>32</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>3</SubIdx><Name>Shift time</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>64</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>4</SubIdx><Name>Sync modes supported</Name><Type>UINT</Type><BitSize>16</BitSize><BitOffs>96</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>5</SubIdx><Name>Minimum cycle time</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>112</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>6</SubIdx><Name>Calc and copy time</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>144</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>9</SubIdx><Name>Delay time</Name><Type>UDINT</Type><BitSize>32</BitSize><BitOffs>176</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>11</SubIdx><Name>SM event missed counter</Name><Type>UINT</Type><BitSize>16</BitSize><BitOffs>208</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>12</SubIdx><Name>Cycle time too small counter</Name><Type>UINT</Type><BitSize>16</BitSize><BitOffs>224</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>32</SubIdx><Name>Sync error</Name><Type>BOOL</Type><BitSize>1</BitSize><BitOffs>240</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
              </DataType>
              <DataType><Name>DT60E4</Name><BitSize>48</BitSize>
                <SubItem><SubIdx>0</SubIdx><Name>Number of entries</Name><Type>USINT</Type><BitSize>8</BitSize><BitOffs>0</BitOffs><Flags><Access>ro</Access></Flags></SubItem>
                <SubItem><SubIdx>1</SubIdx><Name>Additional position actual value 1</Name><Type>DINT</Type><BitSize>32</BitSize><BitOffs>16</BitOffs><Flags><Access>ro</Access><PdoMapping>T</PdoMapping></Flags></SubItem>
              </DataType>
            </DataTypes>
            <Objects>
              <Object><Index>#x1000</Index><Name>Device type</Name><Type>UDINT</Type><BitSize>32</BitSize><Info><DefaultData>92010200</DefaultData></Info><Flags><Access>ro</Access></Flags></Object>
              <Object><Index>#x1001</Index><Name>Error register</Name><Type>USINT</Type><BitSize>8</BitSize><Info><DefaultData>00</DefaultData></Info><Flags><Access>ro</Access></Flags></Object>
              <Object><Index>#x1008</Index><Name>Manufacturer device name</Name><Type>STRING(16)</Type><BitSize>128</BitSize><Info><DefaultData>44454C54412D454341542D4452495645</DefaultData></Info><Flags><Access>ro</Access></Flags></Object>
              <Object><Index>#x1018</Index><Name>Identity</Name><Type>DT1018</Type><BitSize>144</BitSize><Info>
                <SubItem><Name>Number of entries</Name><Info><DefaultData>04</DefaultData></Info></SubItem>
                <SubItem><Name>Vendor ID</Name><Info><DefaultData>E10D0000</DefaultData></Info></SubItem>
                <SubItem><Name>Product code</Name><Info><DefaultData>02040000</DefaultData></Info></SubItem>
                <SubItem><Name>Revision</Name><Info><DefaultData>01000000</DefaultData></Info></SubItem>
                <SubItem><Name>Serial number</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
              </Info></Object>
              <Object><Index>#x10F1</Index><Name>Error settings</Name><Type>DT10F1</Type><BitSize>64</BitSize><Info>
                <SubItem><Name>Number of entries</Name><Info><DefaultData>02</DefaultData></Info></SubItem>
                <SubItem><Name>Local error reaction</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
                <SubItem><Name>Sync error counter limit</Name><Info><DefaultData>0400</DefaultData></Info></SubItem>
              </Info></Object>
              <Object><Index>#x1600</Index><Name>RxPDO mapping</Name><Type>DT1600</Type><BitSize>272</BitSize><Info>
                <SubItem><Name>Number of entries</Name><Info><DefaultData>01</DefaultData></Info></SubItem>
                <SubItem><Name>Entry 1</Name><Info><DefaultData>10004060</DefaultData></Info></SubItem>
                <SubItem><Name>Entry 2</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
                <SubItem><Name>Entry 3</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
                <SubItem><Name>Entry 4</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
                <SubItem><Name>Entry 5</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
                <SubItem><Name>Entry 6</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
                <SubItem><Name>Entry 7</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
                <SubItem><Name>Entry 8</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
              </Info></Object>
              <Object><Index>#x1A00</Index><Name>TxPDO mapping</Name><Type>DT1A00</Type><BitSize>272</BitSize><Info>
                <SubItem><Name>Number of entries</Name><Info><DefaultData>02</DefaultData></Info></SubItem>
                <SubItem><Name>Entry 1</Name><Info><DefaultData>10004160</DefaultData></Info></SubItem>
                <SubItem><Name>Entry 2</Name><Info><DefaultData>20006460</DefaultData></Info></SubItem>
                <SubItem><Name>Entry 3</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
                <SubItem><Name>Entry 4</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
                <SubItem><Name>Entry 5</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
                <SubItem><Name>Entry 6</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
                <SubItem><Name>Entry 7</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
                <SubItem><Name>Entry 8</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
              </Info></Object>
              <Object><Index>#x1C00</Index><Name>Sync manager communication type</Name><Type>DT1C00</Type><BitSize>48</BitSize><Info>
                <SubItem><Name>Number of sync managers</Name><Info><DefaultData>04</DefaultData></Info></SubItem>
                <SubItem><Name>SM 0</Name><Info><DefaultData>01</DefaultData></Info></SubItem>
                <SubItem><Name>SM 1</Name><Info><DefaultData>02</DefaultData></Info></SubItem>
                <SubItem><Name>SM 2</Name><Info><DefaultData>03</DefaultData></Info></SubItem>
                <SubItem><Name>SM 3</Name><Info><DefaultData>04</DefaultData></Info></SubItem>
              </Info></Object>
              <Object><Index>#x1C12</Index><Name>RxPDO assign</Name><Type>DT1C12</Type><BitSize>32</BitSize><Info>
                <SubItem><Name>Number of assigned PDOs</Name><Info><DefaultData>01</DefaultData></Info></SubItem>
                <SubItem><Name>PDO 1</Name><Info><DefaultData>0016</DefaultData></Info></SubItem>
              </Info></Object>
              <Object><Index>#x1C13</Index><Name>TxPDO assign</Name><Type>DT1C13</Type><BitSize>32</BitSize><Info>
                <SubItem><Name>Number of assigned PDOs</Name><Info><DefaultData>01</DefaultData></Info></SubItem>
                <SubItem><Name>PDO 1</Name><Info><DefaultData>001A</DefaultData></Info></SubItem>
              </Info></Object>
              <Object><Index>#x1C32</Index><Name>SM output parameter</Name><Type>DT1C32</Type><BitSize>241</BitSize><Info>
                <SubItem><Name>Number of entries</Name><Info><DefaultData>20</DefaultData></Info></SubItem>
                <SubItem><Name>Sync mode</Name><Info><DefaultData>0000</DefaultData></Info></SubItem>
                <SubItem><Name>Cycle time</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
                <SubItem><Name>Shift time</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
                <SubItem><Name>Sync modes supported</Name><Info><DefaultData>0100</DefaultData></Info></SubItem>
                <SubItem><Name>Minimum cycle time</Name><Info><DefaultData>48E80100</DefaultData></Info></SubItem>
                <SubItem><Name>Calc and copy time</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
                <SubItem><Name>Delay time</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
                <SubItem><Name>SM event missed counter</Name><Info><DefaultData>0000</DefaultData></Info></SubItem>
                <SubItem><Name>Cycle time too small counter</Name><Info><DefaultData>0000</DefaultData></Info></SubItem>
                <SubItem><Name>Sync error</Name><Info><DefaultData>00</DefaultData></Info></SubItem>
              </Info></Object>
              <Object><Index>#x1C33</Index><Name>SM input parameter</Name><Type>DT1C33</Type><BitSize>241</BitSize><Info>
                <SubItem><Name>Number of entries</Name><Info><DefaultData>20</DefaultData></Info></SubItem>
                <SubItem><Name>Sync mode</Name><Info><DefaultData>0000</DefaultData></Info></SubItem>
                <SubItem><Name>Cycle time</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
                <SubItem><Name>Shift time</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
                <SubItem><Name>Sync modes supported</Name><Info><DefaultData>0100</DefaultData></Info></SubItem>
                <SubItem><Name>Minimum cycle time</Name><Info><DefaultData>48E80100</DefaultData></Info></SubItem>
                <SubItem><Name>Calc and copy time</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
                <SubItem><Name>Delay time</Name><Info><DefaultData>00000000</DefaultData></Info></SubItem>
                <SubItem><Name>SM event missed counter</Name><Info><DefaultData>0000</DefaultData></Info></SubItem>
                <SubItem><Name>Cycle time too small counter</Name><Info><DefaultData>0000</DefaultData></Info></SubItem>
                <SubItem><Name>Sync error</Name><Info><DefaultData>00</DefaultData></Info></SubItem>
              </Info></Object>
              <Object><Index>#x6007</Index><Name>Abort connection option code</Name><Type>INT</Type><BitSize>16</BitSize><Info><DefaultData>0100</DefaultData></Info><Flags><Access>rw</Access></Flags></Object>
              <Object><Index>#x603F</Index><Name>Error code</Name><Type>UINT</Type><BitSize>16</BitSize><Flags><Access>ro</Access><PdoMapping>T</PdoMapping></Flags></Object>
              <Object><Index>#x6040</Index><Name>Controlword</Name><Type>UINT</Type><BitSize>16</BitSize><Flags><Access>rw</Access><PdoMapping>R</PdoMapping></Flags></Object>
              <Object><Index>#x6041</Index><Name>Statusword</Name><Type>UINT</Type><BitSize>16</BitSize><Flags><Access>ro</Access><PdoMapping>T</PdoMapping></Flags></Object>
              <Object><Index>#x605A</Index><Name>Quick stop option code</Name><Type>INT</Type><BitSize>16</BitSize><Info><DefaultData>0600</DefaultData></Info><Flags><Access>ro</Access></Flags></Object>
              <Object><Index>#x6060</Index><Name>Modes of operation</Name><Type>SINT</Type><BitSize>8</BitSize><Flags><Access>rw</Access><PdoMapping>R</PdoMapping></Flags></Object>
              <Object><Index>#x6061</Index><Name>Modes of operation display</Name><Type>SINT</Type><BitSize>8</BitSize><Flags><Access>ro</Access><PdoMapping>T</PdoMapping></Flags></Object>
              <Object><Index>#x6064</Index><Name>Position actual value</Name><Type>DINT</Type><BitSize>32</BitSize><Flags><Access>ro</Access><PdoMapping>T</PdoMapping></Flags></Object>
              <Object><Index>#x606C</Index><Name>Velocity actual value</Name><Type>DINT</Type><BitSize>32</BitSize><Flags><Access>ro</Access><PdoMapping>T</PdoMapping></Flags></Object>
              <Object><Index>#x6071</Index><Name>Target torque</Name><Type>INT</Type><BitSize>16</BitSize><Flags><Access>rw</Access><PdoMapping>R</PdoMapping></Flags></Object>
              <Object><Index>#x6072</Index><Name>Max torque</Name><Type>UINT</Type><BitSize>16</BitSize><Info><DefaultData>B80B</DefaultData></Info><Flags><Access>rw</Access></Flags></Object>
              <Object><Index>#x6076</Index><Name>Motor rated torque</Name><Type>UDINT</Type><BitSize>32</BitSize><Info><DefaultData>D0070000</DefaultData></Info><Flags><Access>ro</Access></Flags></Object>
              <Object><Index>#x6077</Index><Name>Torque actual value</Name><Type>INT</Type><BitSize>16</BitSize><Flags><Access>ro</Access><PdoMapping>T</PdoMapping></Flags></Object>
              <Object><Index>#x60E4</Index><Name>Additional position actual value</Name><Type>DT60E4</Type><BitSize>48</BitSize><Info>
                <SubItem><Name>Number of entries</Name><Info><DefaultData>01</DefaultData></Info></SubItem>
                <SubItem><Name>Additional position actual value 1</Name></SubItem>
              </Info></Object>
              <Object><Index>#x6502</Index><Name>Supported drive modes</Name><Type>UDINT</Type><BitSize>32</BitSize><Info><DefaultData>00020000</DefaultData></Info><Flags><Access>ro</Access></Flags></Object>
            </Objects>
          </Dictionary>
        </Profile>
        <Fmmu>Outputs</Fmmu>
        <Fmmu>Inputs</Fmmu>
        <Sm DefaultSize="128" StartAddress="#x1000" ControlByte="#x26" Enable="1">MBoxOut</Sm>
        <Sm DefaultSize="128" StartAddress="#x1080" ControlByte="#x22" Enable="1">MBoxIn</Sm>
        <Sm StartAddress="#x1100" ControlByte="#x64" Enable="1">Outputs</Sm>
        <Sm StartAddress="#x1180" ControlByte="#x20" Enable="1">Inputs</Sm>
        <RxPdo Fixed="false" Mandatory="true" Sm="2">
          <Index>#x1600</Index>
          <Name>RxPDO</Name>
          <Entry><Index>#x6040</Index><SubIndex>0</SubIndex><BitLen>16</BitLen><Name>Controlword</Name><DataType>UINT</DataType></Entry>
          <Entry><Index>#x6060</Index><SubIndex>0</SubIndex><BitLen>8</BitLen><Name>Modes of operation</Name><DataType>SINT</DataType></Entry>
          <Entry><Index>#x6071</Index><SubIndex>0</SubIndex><BitLen>16</BitLen><Name>Target torque</Name><DataType>INT</DataType></Entry>
        </RxPdo>
        <TxPdo Fixed="false" Mandatory="true" Sm="3">
          <Index>#x1A00</Index>
          <Name>TxPDO</Name>
          <Entry><Index>#x6041</Index><SubIndex>0</SubIndex><BitLen>16</BitLen><Name>Statusword</Name><DataType>UINT</DataType></Entry>
          <Entry><Index>#x6061</Index><SubIndex>0</SubIndex><BitLen>8</BitLen><Name>Modes of operation display</Name><DataType>SINT</DataType></Entry>
          <Entry><Index>#x6064</Index><SubIndex>0</SubIndex><BitLen>32</BitLen><Name>Position actual value</Name><DataType>DINT</DataType></Entry>
          <Entry><Index>#x606C</Index><SubIndex>0</SubIndex><BitLen>32</BitLen><Name>Velocity actual value</Name><DataType>DINT</DataType></Entry>
          <Entry><Index>#x6077</Index><SubIndex>0</SubIndex><BitLen>16</BitLen><Name>Torque actual value</Name><DataType>INT</DataType></Entry>
          <Entry><Index>#x603F</Index><SubIndex>0</SubIndex><BitLen>16</BitLen><Name>Error code</Name><DataType>UINT</DataType></Entry>
        </TxPdo>
        <Mailbox DataLinkLayer="true">
          <CoE SdoInfo="true" PdoAssign="true" PdoConfig="true" CompleteAccess="false" SegmentedSdo="false"/>
        </Mailbox>
        <Dc>
          <OpMode><Name>DC</Name><Desc>DC SYNC0: outputs act and inputs latch on SYNC0</Desc><AssignActivate>#x0300</AssignActivate><CycleTimeSync0 Factor="1">0</CycleTimeSync0><ShiftTimeSync0>0</ShiftTimeSync0></OpMode>
          <OpMode><Name>FreeRun</Name><Desc>Free run: on the frame's arrival</Desc><AssignActivate>#x0000</AssignActivate></OpMode>
        </Dc>
        <Eeprom>
          <ByteSize>512</ByteSize>
          <ConfigData>0000000000000000000000000000</ConfigData>
        </Eeprom>
      </Device>
    </Devices>
  </Descriptions>
</EtherCATInfo>
